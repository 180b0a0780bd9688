<?xml version="1.0"?>
<!-- ABB YuMi (IRB 14000), kinematics only. Written for sgim from the facts in docs/world.md#the-yumis-kinematics
     (joint origins of the public yumi_description, BSD 2-clause; joint_3 origin x = -0.0405).
     Joints in chain order 1, 2, 7, 3, 4, 5, 6. Tool frames: yumi_gripper_base_* (ABB flange, tool0),
     yumi_tip_* (fingertip, 0.1429 m along link_7 +z) and yumi_hand_bottom_* (end face of the hand,
     0.100 m along link_7 +z: the physical setup's end effector). -->
<robot name="yumi">
  <link name="yumi_body"/>
  <!-- right arm -->
  <link name="yumi_link_1_r"/>
  <joint name="yumi_joint_1_r" type="revolute">
    <parent link="yumi_body"/>
    <child link="yumi_link_1_r"/>
    <origin xyz="0.05355 -0.0725 0.41492" rpy="-0.9795 -0.5682 -2.3155"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.94088" upper="2.94088" effort="300" velocity="3.141593"/>
  </joint>
  <link name="yumi_link_2_r"/>
  <joint name="yumi_joint_2_r" type="revolute">
    <parent link="yumi_link_1_r"/>
    <child link="yumi_link_2_r"/>
    <origin xyz="0.03 0 0.1" rpy="1.570796 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.504547" upper="0.759218" effort="300" velocity="3.141593"/>
  </joint>
  <link name="yumi_link_3_r"/>
  <joint name="yumi_joint_7_r" type="revolute">
    <parent link="yumi_link_2_r"/>
    <child link="yumi_link_3_r"/>
    <origin xyz="-0.03 0.17283 0" rpy="-1.570796 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.94088" upper="2.94088" effort="300" velocity="3.141593"/>
  </joint>
  <link name="yumi_link_4_r"/>
  <joint name="yumi_joint_3_r" type="revolute">
    <parent link="yumi_link_3_r"/>
    <child link="yumi_link_4_r"/>
    <origin xyz="-0.0405 0 0.07873" rpy="1.570796 -1.570796 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.155482" upper="1.396263" effort="300" velocity="3.141593"/>
  </joint>
  <link name="yumi_link_5_r"/>
  <joint name="yumi_joint_4_r" type="revolute">
    <parent link="yumi_link_4_r"/>
    <child link="yumi_link_5_r"/>
    <origin xyz="0.0405 0.16461 0" rpy="-1.570796 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-5.061455" upper="5.061455" effort="300" velocity="6.981317"/>
  </joint>
  <link name="yumi_link_6_r"/>
  <joint name="yumi_joint_5_r" type="revolute">
    <parent link="yumi_link_5_r"/>
    <child link="yumi_link_6_r"/>
    <origin xyz="-0.027 0 0.10039" rpy="1.570796 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.53589" upper="2.408554" effort="300" velocity="6.981317"/>
  </joint>
  <link name="yumi_link_7_r"/>
  <joint name="yumi_joint_6_r" type="revolute">
    <parent link="yumi_link_6_r"/>
    <child link="yumi_link_7_r"/>
    <origin xyz="0.027 0.029 0" rpy="-1.570796 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.996804" upper="3.996804" effort="300" velocity="6.981317"/>
  </joint>
  <link name="yumi_gripper_base_r"/>
  <joint name="yumi_gripper_base_joint_r" type="fixed">
    <parent link="yumi_link_7_r"/>
    <child link="yumi_gripper_base_r"/>
    <origin xyz="0 0 0.007" rpy="0 0 3.141593"/>
  </joint>
  <link name="yumi_tip_r"/>
  <joint name="yumi_tip_joint_r" type="fixed">
    <parent link="yumi_link_7_r"/>
    <child link="yumi_tip_r"/>
    <origin xyz="0 0 0.1429" rpy="0 0 0"/>
  </joint>
  <link name="yumi_hand_bottom_r"/>
  <joint name="yumi_hand_bottom_joint_r" type="fixed">
    <parent link="yumi_link_7_r"/>
    <child link="yumi_hand_bottom_r"/>
    <origin xyz="0 0 0.100" rpy="0 0 0"/>
  </joint>
  <!-- left arm -->
  <link name="yumi_link_1_l"/>
  <joint name="yumi_joint_1_l" type="revolute">
    <parent link="yumi_body"/>
    <child link="yumi_link_1_l"/>
    <origin xyz="0.05355 0.0725 0.41492" rpy="0.9781 -0.5716 2.3180"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.94088" upper="2.94088" effort="300" velocity="3.141593"/>
  </joint>
  <link name="yumi_link_2_l"/>
  <joint name="yumi_joint_2_l" type="revolute">
    <parent link="yumi_link_1_l"/>
    <child link="yumi_link_2_l"/>
    <origin xyz="0.03 0 0.1" rpy="1.570796 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.504547" upper="0.759218" effort="300" velocity="3.141593"/>
  </joint>
  <link name="yumi_link_3_l"/>
  <joint name="yumi_joint_7_l" type="revolute">
    <parent link="yumi_link_2_l"/>
    <child link="yumi_link_3_l"/>
    <origin xyz="-0.03 0.17283 0" rpy="-1.570796 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.94088" upper="2.94088" effort="300" velocity="3.141593"/>
  </joint>
  <link name="yumi_link_4_l"/>
  <joint name="yumi_joint_3_l" type="revolute">
    <parent link="yumi_link_3_l"/>
    <child link="yumi_link_4_l"/>
    <origin xyz="-0.0405 0 0.07873" rpy="1.570796 -1.570796 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.155482" upper="1.396263" effort="300" velocity="3.141593"/>
  </joint>
  <link name="yumi_link_5_l"/>
  <joint name="yumi_joint_4_l" type="revolute">
    <parent link="yumi_link_4_l"/>
    <child link="yumi_link_5_l"/>
    <origin xyz="0.0405 0.16461 0" rpy="-1.570796 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-5.061455" upper="5.061455" effort="300" velocity="6.981317"/>
  </joint>
  <link name="yumi_link_6_l"/>
  <joint name="yumi_joint_5_l" type="revolute">
    <parent link="yumi_link_5_l"/>
    <child link="yumi_link_6_l"/>
    <origin xyz="-0.027 0 0.10039" rpy="1.570796 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.53589" upper="2.408554" effort="300" velocity="6.981317"/>
  </joint>
  <link name="yumi_link_7_l"/>
  <joint name="yumi_joint_6_l" type="revolute">
    <parent link="yumi_link_6_l"/>
    <child link="yumi_link_7_l"/>
    <origin xyz="0.027 0.029 0" rpy="-1.570796 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.996804" upper="3.996804" effort="300" velocity="6.981317"/>
  </joint>
  <link name="yumi_gripper_base_l"/>
  <joint name="yumi_gripper_base_joint_l" type="fixed">
    <parent link="yumi_link_7_l"/>
    <child link="yumi_gripper_base_l"/>
    <origin xyz="0 0 0.007" rpy="0 0 3.141593"/>
  </joint>
  <link name="yumi_tip_l"/>
  <joint name="yumi_tip_joint_l" type="fixed">
    <parent link="yumi_link_7_l"/>
    <child link="yumi_tip_l"/>
    <origin xyz="0 0 0.1429" rpy="0 0 0"/>
  </joint>
  <link name="yumi_hand_bottom_l"/>
  <joint name="yumi_hand_bottom_joint_l" type="fixed">
    <parent link="yumi_link_7_l"/>
    <child link="yumi_hand_bottom_l"/>
    <origin xyz="0 0 0.100" rpy="0 0 0"/>
  </joint>
</robot>
